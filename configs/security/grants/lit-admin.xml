<!-- lit-admin: what a client may, plus model control (load, unload, swap) -->
<publish>
  <topics>
    <topic>rq/lit/policyRequest</topic>
    <topic>rq/lit/controlRequest</topic>
  </topics>
</publish>
<subscribe>
  <topics>
    <topic>rr/lit/policyReply</topic>
    <topic>rr/lit/controlReply</topic>
    <topic>lit/metadata</topic>
    <topic>lit/status</topic>
  </topics>
</subscribe>
