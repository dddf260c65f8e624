<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS 2.9 QoS profiles of the powerflex service (idl/README.md, shared/FASTDDS_NOTES.md).
  Load with DomainParticipantFactory::load_XML_profiles_file(path), or point
  FASTRTPS_DEFAULT_PROFILES_FILE at this file (2.9.1 ignores FASTDDS_DEFAULT_PROFILES_FILE).
  The names are also constants in idl/include/powerflex/idl/conversion.h (TopicSpec,
  kParticipantProfile*); tests/idl/qos_profiles_test.cc loads every one of them.

  Participant profiles
    powerflex_participant       default profile. One machine: UDPv4 restricted to 127.0.0.1
                                (4 MiB socket buffers), no builtin transports. Announcement
                                every 1 s, lease 20 s (Fast DDS's default): a participant is
                                dropped only after 20 s of silence. Why not shorter: a peer
                                dropped by one side only (a process paused, or a link cut,
                                for just over the lease) can stay cut off for good in 2.9.1
                                (docs/fastdds.md, "A peer dropped on one side only"). A
                                stopped process's endpoints unmatch at once (their DISPOSEs);
                                a dead worker is found by the coordinator's own 3 s heartbeat
                                (its worker-lease option), not by this lease.
    powerflex_participant_lan   the same timing, UDPv4 on every interface (several hosts).

  No shared memory by default: in Fast DDS 2.9.1 a process restarted after a SIGKILL can reuse
  the dead one's shared-memory port, and the peers that keep running go on writing into the
  segment it replaced, so the restarted coordinator (or controller) never hears from them
  (seen here: faults_coordinator_restart waited 150 s for workers that were sending; upstream:
  eProsima/Fast-DDS issue 5053, PR 4728). Surviving a crash is a requirement here; loopback
  UDP with 4 MiB buffers delivered 1 MB samples about as fast (shared/FASTDDS_NOTES.md) and
  this service's messages are far smaller. The powerflex_shm descriptor stays defined for
  whoever wants it (add it to a participant's userTransports).

  Endpoint profiles (data_writer / data_reader, "<name>_writer" and "<name>_reader")
    powerflex_jobs_*      topic "job" (JobSpec)
    powerflex_models_*    topic "model" (ModelMsg)
    powerflex_reach_*     topic "reach" (ReachLayerMsg)
    powerflex_requests_*  topic "job_request" (JobRequestMsg)
                          No key (issue 16, docs/fastdds.md: a keyed reader of Fast DDS 2.9.1
                          aborts when a writer's GAP covers a fragmented sample it has partly
                          received; these types are large enough to be fragmented). RELIABLE,
                          TRANSIENT_LOCAL. Writers KEEP_LAST 1000 (jobs, requests) or 100000
                          (models, reach layers) samples for late joiners; a receiver keeps the
                          newest per job and step itself. Readers KEEP_ALL 256: no peer can
                          push a real sample out of a reader before the process has taken and
                          validated it. A full reader refuses a sample and asks for it again
                          at the writer's next heartbeat once its process has taken, so a late
                          joiner takes a longer history in rounds (docs/fastdds.md: 2048
                          models through a reader of 256 in a test).
    powerflex_tasks_*     topic "task" (TaskMsg, no key)
                          RELIABLE, VOLATILE; writer KEEP_LAST 5000, reader KEEP_ALL 256
    powerflex_results_*   topic "result" (ResultMsg, no key)
                          RELIABLE, VOLATILE; writer KEEP_LAST 5000, reader KEEP_ALL 256
                          As above, 256 is what a peer can make a reader hold, not what a
                          writer may send between two takes (docs/fastdds.md, issue 16 item 5).
                          Writers KEEP_LAST, not KEEP_ALL: a KEEP_ALL writer whose history is
                          full waits for every reliable reader's acknowledgement, so one reader
                          that falls behind or never takes (any peer's) stopped every worker's
                          results, and with them all training (the chaos soak without kills,
                          issue 16). KEEP_LAST drops the oldest sample for that reader instead;
                          a task or result it misses is sent again by the scheduler's deadline.
    powerflex_status_*    topic "worker_status" (WorkerStatusMsg, key worker_id)
                          RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1 per key, 10000 workers
    powerflex_progress_*  topic "job_progress" (JobProgressMsg, key job_id)
                          RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1 per key, 1000 jobs; readers
                          KEEP_LAST 8 per key: an instance's history is shared by every
                          writer, so with 1 a peer's malformed sample on a job's key replaced
                          the service's before the reader took it, and `powerflex jobs` did
                          not list the job (the chaos soak, issue 16); the reader keeps the
                          newest valid one itself
                          These two are keyed: their types are bounded small (a few hundred
                          bytes), so no DDS writer fragments them, and a reader refuses any
                          larger sample before it stores a fragment of it.

  Memory (issue 16): every type is bounded (idl/powerflex.idl). Every reader of the six bulk
  topics is PREALLOCATED: it holds each sample in a slot of the type's maximum serialized size
  (calloc'd: only the bytes of the samples it held are resident while glibc serves it fresh
  pages; memory it reuses is cleared, so resident in full: docs/fastdds.md) and refuses any
  larger sample before storing a byte of it, so what a peer can make a reader hold is at most its max_samples
  times the type's maximum (docs/fastdds.md lists both). Writers are DYNAMIC: each sample is
  allocated at its own size, so a TRANSIENT_LOCAL history of 100000 models costs what they are.
  allocated_samples 1: nothing is reserved before it is needed.

  Writers announce what they hold every 0.2 s (heartbeatPeriod; Fast DDS's default is 3 s), so
  a reader recovers a lost datagram, or a sample it refused while full, within 0.2 s: under
  the hostile peer's flood a lost task or result otherwise cost 3 s each (issue 16).

  Common to all endpoints:
    - data sharing OFF: one delivery path (the transport) for every topic; bounded types would
      otherwise switch to data sharing on their own.
    - writers block at most 5 s in write() when their history is full of unacknowledged
      samples (KEEP_ALL) before write() fails.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>powerflex_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>powerflex_udp_loopback</transport_id>
        <type>UDPv4</type>
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>powerflex_udp_lan</transport_id>
        <type>UDPv4</type>
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="powerflex_participant" is_default_profile="true">
      <rtps>
        <name>powerflex</name>
        <builtin>
          <discovery_config>
            <leaseDuration>
              <sec>20</sec>
            </leaseDuration>
            <leaseAnnouncement>
              <sec>1</sec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
        <userTransports>
          <transport_id>powerflex_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>

    <participant profile_name="powerflex_participant_lan">
      <rtps>
        <name>powerflex</name>
        <builtin>
          <discovery_config>
            <leaseDuration>
              <sec>20</sec>
            </leaseDuration>
            <leaseAnnouncement>
              <sec>1</sec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
        <userTransports>
          <transport_id>powerflex_udp_lan</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>

    <data_writer profile_name="powerflex_jobs_writer">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>200000000</nanosec>
        </heartbeatPeriod>
      </times>
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>1000</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>1000</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>1000</max_samples_per_instance>
          <allocated_samples>1</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>TRANSIENT_LOCAL</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
          <max_blocking_time>
            <sec>5</sec>
          </max_blocking_time>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    </data_writer>

    <data_reader profile_name="powerflex_jobs_reader">
      <topic>
        <historyQos>
          <kind>KEEP_ALL</kind>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>256</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>256</max_samples_per_instance>
          <allocated_samples>1</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>TRANSIENT_LOCAL</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED</historyMemoryPolicy>
    </data_reader>

    <data_writer profile_name="powerflex_models_writer">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>200000000</nanosec>
        </heartbeatPeriod>
      </times>
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>100000</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>100000</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>100000</max_samples_per_instance>
          <allocated_samples>1</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>TRANSIENT_LOCAL</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
          <max_blocking_time>
            <sec>5</sec>
          </max_blocking_time>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    </data_writer>

    <data_reader profile_name="powerflex_models_reader">
      <topic>
        <historyQos>
          <kind>KEEP_ALL</kind>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>256</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>256</max_samples_per_instance>
          <allocated_samples>1</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>TRANSIENT_LOCAL</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED</historyMemoryPolicy>
    </data_reader>

    <data_writer profile_name="powerflex_reach_writer">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>200000000</nanosec>
        </heartbeatPeriod>
      </times>
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>100000</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>100000</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>100000</max_samples_per_instance>
          <allocated_samples>1</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>TRANSIENT_LOCAL</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
          <max_blocking_time>
            <sec>5</sec>
          </max_blocking_time>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    </data_writer>

    <data_reader profile_name="powerflex_reach_reader">
      <topic>
        <historyQos>
          <kind>KEEP_ALL</kind>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>256</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>256</max_samples_per_instance>
          <allocated_samples>1</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>TRANSIENT_LOCAL</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED</historyMemoryPolicy>
    </data_reader>

    <data_writer profile_name="powerflex_tasks_writer">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>200000000</nanosec>
        </heartbeatPeriod>
      </times>
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>5000</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>5000</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>5000</max_samples_per_instance>
          <allocated_samples>1</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>VOLATILE</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
          <max_blocking_time>
            <sec>5</sec>
          </max_blocking_time>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    </data_writer>

    <data_reader profile_name="powerflex_tasks_reader">
      <topic>
        <historyQos>
          <kind>KEEP_ALL</kind>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>256</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>256</max_samples_per_instance>
          <allocated_samples>1</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>VOLATILE</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED</historyMemoryPolicy>
    </data_reader>

    <data_writer profile_name="powerflex_results_writer">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>200000000</nanosec>
        </heartbeatPeriod>
      </times>
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>5000</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>5000</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>5000</max_samples_per_instance>
          <allocated_samples>1</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>VOLATILE</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
          <max_blocking_time>
            <sec>5</sec>
          </max_blocking_time>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    </data_writer>

    <data_reader profile_name="powerflex_results_reader">
      <topic>
        <historyQos>
          <kind>KEEP_ALL</kind>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>256</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>256</max_samples_per_instance>
          <allocated_samples>1</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>VOLATILE</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED</historyMemoryPolicy>
    </data_reader>

    <data_writer profile_name="powerflex_status_writer">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>200000000</nanosec>
        </heartbeatPeriod>
      </times>
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>1</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>10000</max_samples>
          <max_instances>10000</max_instances>
          <max_samples_per_instance>1</max_samples_per_instance>
          <allocated_samples>100</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>TRANSIENT_LOCAL</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
          <max_blocking_time>
            <sec>5</sec>
          </max_blocking_time>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>

    <data_reader profile_name="powerflex_status_reader">
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>1</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>10000</max_samples>
          <max_instances>10000</max_instances>
          <max_samples_per_instance>1</max_samples_per_instance>
          <allocated_samples>100</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>TRANSIENT_LOCAL</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>

    <data_writer profile_name="powerflex_progress_writer">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>200000000</nanosec>
        </heartbeatPeriod>
      </times>
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>1</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>1000</max_samples>
          <max_instances>1000</max_instances>
          <max_samples_per_instance>1</max_samples_per_instance>
          <allocated_samples>100</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>TRANSIENT_LOCAL</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
          <max_blocking_time>
            <sec>5</sec>
          </max_blocking_time>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>

    <data_reader profile_name="powerflex_progress_reader">
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>8</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>8000</max_samples>
          <max_instances>1000</max_instances>
          <max_samples_per_instance>8</max_samples_per_instance>
          <allocated_samples>100</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>TRANSIENT_LOCAL</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
    <data_writer profile_name="powerflex_requests_writer">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>200000000</nanosec>
        </heartbeatPeriod>
      </times>
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>1000</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>1000</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>1000</max_samples_per_instance>
          <allocated_samples>1</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>TRANSIENT_LOCAL</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
          <max_blocking_time>
            <sec>5</sec>
          </max_blocking_time>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="powerflex_requests_reader">
      <topic>
        <historyQos>
          <kind>KEEP_ALL</kind>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>256</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>256</max_samples_per_instance>
          <allocated_samples>1</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <durability>
          <kind>TRANSIENT_LOCAL</kind>
        </durability>
        <reliability>
          <kind>RELIABLE</kind>
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED</historyMemoryPolicy>
    </data_reader>
  </profiles>
  <!-- No intraprocess delivery: two participants of one process exchange samples over the
       transport, as two processes do (issue 16; docs/fastdds.md, "A reader that refused samples
       got nothing more from a writer of its own process"). Fast DDS 2.9.1 otherwise hands a
       sample to a reader of the same process directly, and on that path a sample the reader
       refused, its history full, is never offered again, nor anything its writer sends after
       it: the reader asks for nothing (no ACKNACK to a writer of its own process). -->
  <library_settings>
    <intraprocess_delivery>OFF</intraprocess_delivery>
  </library_settings>
</dds>
