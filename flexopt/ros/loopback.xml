<?xml version="1.0" encoding="UTF-8"?>
<!-- flexopt's Cyclone DDS configuration: this machine only. Traffic stays on the loopback
     interface, multicast is off, and participants find each other by unicast to 127.0.0.1
     (participant indices 0-19: up to 20 participants per domain on this machine; a participant
     announces itself every 0.5 s and is gone 3 s after its last sign of life). Used only when
     CYCLONEDDS_URI is unset; a ROS 2 system on rmw_cyclonedds on the same machine joins with
     CYCLONEDDS_URI=file://THIS_FILE (its path: python -c "from flexopt.ros.bus import
     LOOPBACK_CONFIG; print(LOOPBACK_CONFIG)"). -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface address="127.0.0.1"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <LeaseDuration>3 s</LeaseDuration>
      <SPDPInterval>0.5 s</SPDPInterval>
      <MaxAutoParticipantIndex>19</MaxAutoParticipantIndex>
      <Peers>
        <Peer address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
