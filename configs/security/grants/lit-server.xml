<!-- lit-server: takes requests and control commands, publishes replies, metadata and status -->
<publish>
  <topics>
    <topic>rr/lit/policyReply</topic>
    <topic>rr/lit/controlReply</topic>
    <topic>lit/metadata</topic>
    <topic>lit/status</topic>
  </topics>
</publish>
<subscribe>
  <topics>
    <topic>rq/lit/policyRequest</topic>
    <topic>rq/lit/controlRequest</topic>
  </topics>
</subscribe>
