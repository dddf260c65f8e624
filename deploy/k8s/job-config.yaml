# The job that the coordinator trains and the controller drives; both read it from here.
apiVersion: v1
kind: ConfigMap
metadata:
  name: powerflex-job
  labels:
    app.kubernetes.io/name: powerflex
data:
  job: udds-flexible
  mode: flexible
  config: /usr/local/share/powerflex/configs/paper.toml
  cycle: /usr/local/share/powerflex/data/cycle_udds.csv
  from_s: "190"
  to_s: "250"
  domain: "0"
  prefix: powerflex
  # Every process renders its discovery-client profile for this address (entrypoint).
  discovery_server: powerflex-discovery:11811
