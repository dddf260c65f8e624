# A vehicle that replans as it drives: powerflex-controller --online drives UDDS in real time,
# submitting the next 60 s of its plan to the training service every 20 s, and writes
# trajectory.csv, horizons.csv, steps.csv and summary.json to its claim. A Job: it ends when
# the drive does (0: the end in the terminal set, 3: outside it).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: powerflex-online-out
  labels:
    app.kubernetes.io/name: powerflex
    app.kubernetes.io/component: online-controller
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 256Mi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: powerflex-online-controller
  labels:
    app.kubernetes.io/name: powerflex
    app.kubernetes.io/component: online-controller
spec:
  backoffLimit: 2
  template:
    metadata:
      labels:
        app.kubernetes.io/name: powerflex
        app.kubernetes.io/component: online-controller
    spec:
      restartPolicy: OnFailure
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: controller
          image: powerflex:0.1.0
          env:
            # DDS Security (deploy/security/README.md, "Deployments"): the entrypoint renders
            # the client identity's profile from the Secret mounted at /etc/powerflex/pki.
            - name: POWERFLEX_SECURITY
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: security}}
            - name: POWERFLEX_ROLE
              value: client
            - name: POWERFLEX_PEERS
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: peers}}
            - name: DOMAIN
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: domain}}
            - name: PREFIX
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: prefix}}
            - name: POD_NAME
              valueFrom: {fieldRef: {fieldPath: metadata.name}}
          args:
            - powerflex-controller
            - --online
            - --config
            - /usr/local/share/powerflex/configs/online.toml
            - --cycle
            - /usr/local/share/powerflex/data/cycle_udds.csv
            - --horizon
            - "60"
            - --renew
            - "20"
            - --time-scale
            - "1"
            - --job-prefix
            - $(POD_NAME)
            - --out
            - /var/lib/powerflex/online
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
            - name: out
              mountPath: /var/lib/powerflex/online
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
        - name: out
          persistentVolumeClaim:
            claimName: powerflex-online-out
        - name: run
          emptyDir: {}
        - name: tmp
          emptyDir: {}
        # Only this role's files (deploy/k8s/make-secrets.sh): no other role's key, no CA key.
        # Optional so that the unsecured overlay runs without it; secured, the entrypoint
        # refuses to start without these files.
        - name: pki
          secret:
            secretName: powerflex-pki-client
            defaultMode: 0440
            optional: true
