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
                                every 1 s, lease 3 s: a dead peer is unmatched after about 3 s
                                (default lease is 20 s).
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
    powerflex_jobs_*      topic "job" (JobSpec, key job_id)
                          RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1 per key, up to 1000 jobs
    powerflex_models_*    topic "model" (ModelMsg, key job_id + step)
                          RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1 per key, 100000 instances
    powerflex_reach_*     topic "reach" (ReachLayerMsg, key job_id + step)
                          RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1 per key, 100000 instances
                          The readers of these three keep the last 8 per key (writers 1): a
                          bad sample from another writer of the same key (any participant
                          can write one without DDS Security) must not push the real one out
                          of the reader's history before the process has taken and
                          validated it, and a late joiner gets one sample from each writer.
    powerflex_tasks_*     topic "task" (TaskMsg, no key)
                          RELIABLE, VOLATILE, KEEP_ALL (at most 5000 unacknowledged samples)
    powerflex_results_*   topic "result" (ResultMsg, no key)
                          RELIABLE, VOLATILE, KEEP_ALL (at most 5000 unacknowledged samples)
    powerflex_status_*    topic "worker_status" (WorkerStatusMsg, key worker_id)
                          RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1 per key, 10000 workers
    powerflex_progress_*  topic "job_progress" (JobProgressMsg, key job_id)
                          RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1 per key, 1000 jobs
    powerflex_requests_*  topic "job_request" (JobRequestMsg, key job_id): the same, so a
                          service that starts after a submit still receives it

  Common to all endpoints:
    - max_instances is raised from the default 10 (the 11th key's write() fails otherwise) and
      max_samples = max_instances x max_samples_per_instance (entity creation fails if less).
    - historyMemoryPolicy PREALLOCATED_WITH_REALLOC: the bulk sequences are unbounded in the
      IDL, so the preallocated size is small and a payload grows on demand.
    - data sharing OFF: one delivery path (the transport) for every topic; the two small
      status types are bounded and would otherwise switch to data sharing on their own.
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
              <sec>3</sec>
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
              <sec>3</sec>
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

    <data_reader profile_name="powerflex_jobs_reader">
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

    <data_writer profile_name="powerflex_models_writer">
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>1</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>100000</max_samples>
          <max_instances>100000</max_instances>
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

    <data_reader profile_name="powerflex_models_reader">
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>8</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>800000</max_samples>
          <max_instances>100000</max_instances>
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

    <data_writer profile_name="powerflex_reach_writer">
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>1</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>100000</max_samples>
          <max_instances>100000</max_instances>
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

    <data_reader profile_name="powerflex_reach_reader">
      <topic>
        <historyQos>
          <kind>KEEP_LAST</kind>
          <depth>8</depth>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>800000</max_samples>
          <max_instances>100000</max_instances>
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

    <data_writer profile_name="powerflex_tasks_writer">
      <topic>
        <historyQos>
          <kind>KEEP_ALL</kind>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>5000</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>5000</max_samples_per_instance>
          <allocated_samples>100</allocated_samples>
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
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>

    <data_reader profile_name="powerflex_tasks_reader">
      <topic>
        <historyQos>
          <kind>KEEP_ALL</kind>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>5000</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>5000</max_samples_per_instance>
          <allocated_samples>100</allocated_samples>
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
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>

    <data_writer profile_name="powerflex_results_writer">
      <topic>
        <historyQos>
          <kind>KEEP_ALL</kind>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>5000</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>5000</max_samples_per_instance>
          <allocated_samples>100</allocated_samples>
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
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>

    <data_reader profile_name="powerflex_results_reader">
      <topic>
        <historyQos>
          <kind>KEEP_ALL</kind>
        </historyQos>
        <resourceLimitsQos>
          <max_samples>5000</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>5000</max_samples_per_instance>
          <allocated_samples>100</allocated_samples>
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
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>

    <data_writer profile_name="powerflex_status_writer">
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
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
    <data_writer profile_name="powerflex_requests_writer">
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
    <data_reader profile_name="powerflex_requests_reader">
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
        </reliability>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
  </profiles>
</dds>
