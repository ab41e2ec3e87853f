<?xml version="1.0" encoding="UTF-8" ?>
<!-- Cyclone DDS config of lit-serve bound to loopback only (tests, one host): unicast discovery to 127.0.0.1. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>60</MaxAutoParticipantIndex>
      <Peers><Peer address="127.0.0.1"/></Peers>
    </Discovery>
    <Internal>
      <SocketReceiveBufferSize min="4MB"/>
      <SocketSendBufferSize min="4MB"/>
      <!-- a key hash in every keyed sample, the disposes of a leaving endpoint's discovery data included: Fast DDS
           takes an endpoint's key from it, and without one logs "Received change with no Key" and keeps the
           endpoint until its lease expires -->
      <GenerateKeyhash>true</GenerateKeyhash>
    </Internal>
  </Domain>
</CycloneDDS>
