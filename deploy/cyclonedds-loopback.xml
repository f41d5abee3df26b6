<!-- armada's default Cyclone DDS profile: everything stays on the loopback interface.
     Compiled into the binaries (used when CYCLONEDDS_URI is unset); set CYCLONEDDS_URI to
     this file, or to another profile, to change it without rebuilding.
     AllowMulticast=spdp: discovery by multicast on lo (no peer lists, any number of processes),
     data by unicast to matched readers only, so a process is not woken by samples it does not
     subscribe to (on 2 cores that halves the command round trip).
     WriterLingerDuration 200 ms: a reliable writer deleted with samples not yet acknowledged waits
     that long for the acknowledgements (Cyclone's default is 1 s), one writer after another. A
     reader that died without a word (kill -9 of the recorder or the view) stays matched until its
     lease ends (10 s) and never acknowledges, so at the end of a run every process's every writer
     waited out the full linger: the plant of Case 1 took over 5 s to exit and was SIGKILLed. Live
     readers acknowledge within milliseconds here, so 200 ms loses nothing. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain id="any">
    <Internal>
      <WriterLingerDuration>200 ms</WriterLingerDuration>
    </Internal>
    <General>
      <Interfaces>
        <NetworkInterface name="lo" multicast="true"/>
      </Interfaces>
      <AllowMulticast>spdp</AllowMulticast>
    </General>
  </Domain>
</CycloneDDS>
