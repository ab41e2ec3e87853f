<!-- lit-client (lit-client, lit-load, lit-echo, robots): sends requests, reads replies, metadata and status -->
<publish>
  <topics>
    <topic>rq/lit/policyRequest</topic>
  </topics>
</publish>
<subscribe>
  <topics>
    <topic>rr/lit/policyReply</topic>
    <topic>lit/metadata</topic>
    <topic>lit/status</topic>
  </topics>
</subscribe>
