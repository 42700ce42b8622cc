<?xml version="1.0" encoding="UTF-8"?>
<!--
  Cyclone DDS for omniflow on one machine (loopback only), as CI and the tests use it. Graph files
  name it in dds.config; `omniflow monitor` takes it with (dash dash) config or CYCLONEDDS_URI.
  - lo only, no multicast: unicast discovery to 127.0.0.1, trying participant indices 0-20, so
    up to 21 processes (graphs and monitors) share a domain on this machine.
  - a 4 MiB socket receive buffer: a first large sample (a map, an image) is not lost to a full
    socket (../shared/recipes/dds-interop-facts.md).
  The LAN variant is in docs/dds.md: NetworkInterface set to the robot's interface, multicast
  on (or a Peers list of the other machines).
-->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain id="any">
    <General>
      <Interfaces>
        <NetworkInterface name="lo"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Internal>
      <SocketReceiveBufferSize min="4MB"/>
    </Internal>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
      <Peers>
        <Peer Address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
