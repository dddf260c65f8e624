# Workers: a Deployment; scale with `kubectl scale deployment/powerflex-worker --replicas=N`.
# Each worker's id is its pod name (unique), passed with --id.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: powerflex-worker
  labels:
    app.kubernetes.io/name: powerflex
    app.kubernetes.io/component: worker
spec:
  replicas: 4
  selector:
    matchLabels:
      app.kubernetes.io/name: powerflex
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: powerflex
        app.kubernetes.io/component: worker
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001  # the Secret's files are group-readable by it
      containers:
        - name: worker
          image: powerflex:0.1.0
          env:
            - name: POD_NAME
              valueFrom: {fieldRef: {fieldPath: metadata.name}}
            # DDS Security (deploy/security/README.md, "Deployments"): the entrypoint renders
            # the worker identity's profile from the Secret mounted at /etc/powerflex/pki.
            - name: POWERFLEX_SECURITY
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: security}}
            - name: POWERFLEX_ROLE
              value: worker
            - name: POWERFLEX_PEERS
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: peers}}
            - name: DOMAIN
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: domain}}
            - name: PREFIX
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: prefix}}
          args:
            - powerflex-worker
            - --id
            - $(POD_NAME)
            - --threads
            - "1"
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
              memory: 256Mi
      volumes:
        - name: run
          emptyDir: {}
        - name: tmp
          emptyDir: {}
        # Only this role's files (deploy/k8s/make-secrets.sh): no other role's key, no CA key.
        # Optional so that the unsecured overlay runs without it; secured, the entrypoint
        # refuses to start without these files.
        - name: pki
          secret:
            secretName: powerflex-pki-worker
            defaultMode: 0440
            optional: true
