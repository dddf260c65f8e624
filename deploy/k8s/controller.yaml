# The controller: waits for every step's model of the job, drives the cycle (Algorithm 2) and
# writes trajectory.csv and summary.json to its own claim. It exits when done (0 feasible,
# 3 infeasible); as a Deployment it is then restarted and drives again with the models the
# coordinator still serves.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: powerflex-controller-out
  labels:
    app.kubernetes.io/name: powerflex
    app.kubernetes.io/component: controller
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 256Mi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: powerflex-controller
  labels:
    app.kubernetes.io/name: powerflex
    app.kubernetes.io/component: controller
spec:
  replicas: 1
  strategy:
    type: Recreate  # one pod at a time on the ReadWriteOnce claim
  selector:
    matchLabels:
      app.kubernetes.io/name: powerflex
      app.kubernetes.io/component: controller
  template:
    metadata:
      labels:
        app.kubernetes.io/name: powerflex
        app.kubernetes.io/component: controller
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: controller
          image: powerflex:0.1.0
          env:
            # DDS Security (deploy/security/README.md, "Deployments"): the entrypoint renders
            # the controller identity's profile from the Secret mounted at /etc/powerflex/pki.
            - name: POWERFLEX_SECURITY
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: security}}
            - name: POWERFLEX_ROLE
              value: controller
            - name: POWERFLEX_PEERS
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: peers}}
            - name: JOB
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: job}}
            - name: DOMAIN
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: domain}}
            - name: PREFIX
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: prefix}}
          args:
            - powerflex-controller
            - --job
            - $(JOB)
            - --out
            - /var/lib/powerflex/controller/$(JOB)
            - --domain
            - $(DOMAIN)
            - --prefix
            - $(PREFIX)
            - --timeout
            - "0"
            - --health-file
            - /run/powerflex/health.json
          readinessProbe:
            exec:
              command: ["check-health", "/run/powerflex/health.json", "--max-age", "15"]
            initialDelaySeconds: 2
            periodSeconds: 10
            failureThreshold: 3
          volumeMounts:
            - name: out
              mountPath: /var/lib/powerflex/controller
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
              cpu: 250m
              memory: 128Mi
      volumes:
        - name: out
          persistentVolumeClaim:
            claimName: powerflex-controller-out
        - name: run
          emptyDir: {}
        - name: tmp
          emptyDir: {}
        # Only this role's files (deploy/k8s/make-secrets.sh): no other role's key, no CA key.
        # Optional so that the unsecured overlay runs without it; secured, the entrypoint
        # refuses to start without these files.
        - name: pki
          secret:
            secretName: powerflex-pki-controller
            defaultMode: 0440
            optional: true
