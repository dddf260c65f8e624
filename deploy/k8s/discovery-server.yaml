# The Fast DDS discovery server (fast-discovery-server from fastdds-tools, server id 0, whose
# GUID prefix the client profile names) and the Service the clients reach it by.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: powerflex-discovery
  labels:
    app.kubernetes.io/name: powerflex
    app.kubernetes.io/component: discovery-server
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: powerflex
      app.kubernetes.io/component: discovery-server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: powerflex
        app.kubernetes.io/component: discovery-server
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: discovery-server
          image: powerflex:0.1.0
          command: ["fast-discovery-server", "-i", "0", "-l", "0.0.0.0", "-p", "11811"]
          ports:
            - name: discovery
              containerPort: 11811
              protocol: UDP
          readinessProbe:
            # Listening on UDP 11811 (0x2E23).
            exec:
              command: ["sh", "-c", "grep -qi ':2E23 ' /proc/net/udp"]
            periodSeconds: 5
          # SIGTERM leaves its shared-memory files, but the pod's /dev/shm goes with the pod.
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          resources:
            requests:
              cpu: 100m
              memory: 64Mi
---
apiVersion: v1
kind: Service
metadata:
  name: powerflex-discovery
  labels:
    app.kubernetes.io/name: powerflex
    app.kubernetes.io/component: discovery-server
spec:
  selector:
    app.kubernetes.io/name: powerflex
    app.kubernetes.io/component: discovery-server
  ports:
    - name: discovery
      port: 11811
      targetPort: 11811
      protocol: UDP
