<?xml version="1.0" encoding="UTF-8"?>
<!-- Cyclone DDS 0.10 configuration of the tests/interop programs (CYCLONEDDS_URI=file://...):
     the loopback interface only, as powerflex's default participant profile
     (deploy/qos/powerflex_profiles.xml: UDPv4 on 127.0.0.1); multicast on it for SPDP (Linux's
     lo has no MULTICAST flag, so Cyclone would not use it by default). The test adds a
     <Tracing> element through a second URI when it needs the discovery trace. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain id="any">
    <General>
      <Interfaces>
        <NetworkInterface address="127.0.0.1" multicast="true"/>
      </Interfaces>
      <AllowMulticast>true</AllowMulticast>
    </General>
    <Discovery>
      <SPDPInterval>1 s</SPDPInterval>
      <!-- Unicast ports 7410 + 250 x domain + 2 x index, as Fast DDS's, instead of ephemeral
           ones: every RTPS message of the domain is on its 250 ports (a capture can filter). -->
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>100</MaxAutoParticipantIndex>
    </Discovery>
  </Domain>
</CycloneDDS>
