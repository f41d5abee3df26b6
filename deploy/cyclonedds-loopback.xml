<!-- armada's default Cyclone DDS profile: everything stays on the loopback interface.
     Compiled into the binaries (used when CYCLONEDDS_URI is unset); set CYCLONEDDS_URI to
     this file, or to another profile, to change it without rebuilding.
     AllowMulticast=spdp: discovery by multicast on lo (no peer lists, any number of processes),
     data by unicast to matched readers only, so a process is not woken by samples it does not
     subscribe to (on 2 cores that halves the command round trip). -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain id="any">
    <General>
      <Interfaces>
        <NetworkInterface name="lo" multicast="true"/>
      </Interfaces>
      <AllowMulticast>spdp</AllowMulticast>
    </General>
  </Domain>
</CycloneDDS>
