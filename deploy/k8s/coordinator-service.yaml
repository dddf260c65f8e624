# The address every other process announces itself to (POWERFLEX_PEERS, ConfigMap key `peers`):
# a stable ClusterIP in front of the coordinator's pod (the one-job coordinator or the training
# service, both labelled powerflex/dds-peer: coordinator). Discovery is simple discovery by
# unicast, because Fast DDS 2.9.1's discovery server aborts under DDS Security (measured,
# deploy/security/README.md). Only the first discovery message goes through this Service: the
# coordinator answers each participant at the pod address it announced, and all later traffic
# (the authentication handshake, the encrypted topics) is pod to pod. The port is the
# discovery (metatraffic unicast) port of participant 0 of the domain: 7410 + 250 x domain
# (7410 for the ConfigMap's domain 0; change both together). A restarted coordinator pod keeps
# the Service address, so the workers' announcements reach it again.
apiVersion: v1
kind: Service
metadata:
  name: powerflex-coordinator
  labels:
    app.kubernetes.io/name: powerflex
    app.kubernetes.io/component: coordinator
spec:
  selector:
    app.kubernetes.io/name: powerflex
    powerflex/dds-peer: coordinator
  ports:
    - name: discovery
      port: 7410
      targetPort: 7410
      protocol: UDP
