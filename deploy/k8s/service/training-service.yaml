# The training service: one replica (one coordinator per domain and prefix), restarted in
# place on the same claim (Recreate), where it resumes every unfinished job bit-identically.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: powerflex-service-state
  labels:
    app.kubernetes.io/name: powerflex
    app.kubernetes.io/component: training-service
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 4Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: powerflex-training-service
  labels:
    app.kubernetes.io/name: powerflex
    app.kubernetes.io/component: training-service
spec:
  replicas: 1
  strategy:
    type: Recreate  # one service at a time on the ReadWriteOnce claim
  selector:
    matchLabels:
      app.kubernetes.io/name: powerflex
      app.kubernetes.io/component: training-service
  template:
    metadata:
      labels:
        app.kubernetes.io/name: powerflex
        app.kubernetes.io/component: training-service
        powerflex/dds-peer: coordinator  # selected by the Service powerflex-coordinator
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: service
          image: powerflex:0.1.0
          env:
            # DDS Security (deploy/security/README.md, "Deployments"): the entrypoint renders
            # the coordinator identity's profile from the Secret mounted at /etc/powerflex/pki.
            - name: POWERFLEX_SECURITY
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: security}}
            - name: POWERFLEX_ROLE
              value: coordinator
            - name: DOMAIN
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: domain}}
            - name: PREFIX
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: prefix}}
          args:
            - powerflex-coordinator
            - --service
            - --state-dir
            - /var/lib/powerflex/service
            - --max-running
            - "4"
            - --max-queued
            - "64"
            - --retain-finished
            - "16"
            - --domain
            - $(DOMAIN)
            - --prefix
            - $(PREFIX)
            - --health-file
            - /run/powerflex/health.json
          readinessProbe:
            exec:
              command: ["check-health", "/run/powerflex/health.json", "--max-age", "15"]
            initialDelaySeconds: 2
            periodSeconds: 10
            failureThreshold: 3
          volumeMounts:
            - name: state
              mountPath: /var/lib/powerflex/service
            - name: run
              mountPath: /run/powerflex
            - name: tmp
              mountPath: /tmp
            - name: pki
              mountPath: /etc/powerflex/pki
              readOnly: true
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
      volumes:
        - name: state
          persistentVolumeClaim:
            claimName: powerflex-service-state
        - name: run
          emptyDir: {}
        - name: tmp
          emptyDir: {}
        # Only this role's files (deploy/k8s/make-secrets.sh): no other role's key, no CA key.
        # Optional so that the unsecured overlay runs without it; secured, the entrypoint
        # refuses to start without these files.
        - name: pki
          secret:
            secretName: powerflex-pki-coordinator
            defaultMode: 0440
            optional: true
