# The coordinator: one Job per training job, its job directory (checkpoints steps/phi_<k>.json,
# fits.csv, reach.csv, model_set.json, summary.json) on a PersistentVolumeClaim, so a restarted
# pod finds what was already written. After training it keeps serving the models to late
# joiners until the Job is deleted (add --exit-when-done to the args to only train).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: powerflex-jobs
  labels:
    app.kubernetes.io/name: powerflex
    app.kubernetes.io/component: coordinator
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 1Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: powerflex-coordinator
  labels:
    app.kubernetes.io/name: powerflex
    app.kubernetes.io/component: coordinator
spec:
  backoffLimit: 4
  template:
    metadata:
      labels:
        app.kubernetes.io/name: powerflex
        app.kubernetes.io/component: coordinator
        powerflex/dds-peer: coordinator  # selected by the Service powerflex-coordinator
    spec:
      restartPolicy: OnFailure
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: coordinator
          image: powerflex:0.1.0
          env:
            # DDS Security (deploy/security/README.md, "Deployments"): the entrypoint renders
            # the coordinator identity's profile from the Secret mounted at /etc/powerflex/pki.
            - name: POWERFLEX_SECURITY
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: security}}
            - name: POWERFLEX_ROLE
              value: coordinator
            - name: JOB
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: job}}
            - name: MODE
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: mode}}
            - name: CONFIG
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: config}}
            - name: CYCLE
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: cycle}}
            - name: FROM_S
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: from_s}}
            - name: TO_S
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: to_s}}
            - name: DOMAIN
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: domain}}
            - name: PREFIX
              valueFrom: {configMapKeyRef: {name: powerflex-job, key: prefix}}
          # The image's entrypoint runs this after rendering the secured profile of its role.
          args:
            - powerflex-coordinator
            - --config
            - $(CONFIG)
            - --cycle
            - $(CYCLE)
            - --from
            - $(FROM_S)
            - --to
            - $(TO_S)
            - --mode
            - $(MODE)
            - --job
            - $(JOB)
            - --job-dir
            - /var/lib/powerflex/jobs/$(JOB)
            - --domain
            - $(DOMAIN)
            - --prefix
            - $(PREFIX)
            - --health-file
            - /run/powerflex/health.json
          readinessProbe:
            exec:
              command: ["check-health", "/run/powerflex/health.json", "--max-age", "15"]
            initialDelaySeconds: 5
            periodSeconds: 10
            failureThreshold: 3
          volumeMounts:
            - name: jobs
              mountPath: /var/lib/powerflex/jobs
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
        - name: jobs
          persistentVolumeClaim:
            claimName: powerflex-jobs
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
