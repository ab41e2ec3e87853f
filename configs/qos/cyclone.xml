<?xml version="1.0" encoding="UTF-8" ?>
<!-- Cyclone DDS config of lit-serve for a host network. Topic QoS lives in topic_qos() (idl/src/wire.cpp):
     Cyclone 0.10 reads no QoS from XML. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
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
