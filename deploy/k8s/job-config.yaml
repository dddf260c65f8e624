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
  # The PKI (deploy/k8s/make-secrets.sh) is made for this domain and prefix.
  domain: "0"
  prefix: powerflex
  # Every process but the coordinator announces itself to this Service (coordinator-service.yaml).
  peers: powerflex-coordinator
  # DDS Security: "on" (each pod mounts its role's Secret from make-secrets.sh); "off" only to
  # debug (the overlay deploy/k8s-insecure sets it).
  security: "on"
