# The training service on Kubernetes: one long-running powerflex-coordinator --service (its
# state directory on a claim, so a restarted pod resumes every job) and an online controller
# that drives UDDS submitting its horizons to it. It uses the ConfigMap, the coordinator
# Service (which selects the training service's pod too) and the workers of deploy/k8s (the
# workers take tasks of any job), and the role Secrets of deploy/k8s/make-secrets.sh (the
# service runs with the coordinator identity, the online controller with the client one):
#   deploy/k8s/make-secrets.sh ~/powerflex-pki | kubectl apply -f -
#   kubectl apply -f deploy/k8s/job-config.yaml -f deploy/k8s/coordinator-service.yaml \
#     -f deploy/k8s/workers.yaml
#   kubectl apply -k deploy/k8s/service
# (in place of deploy/k8s/coordinator-job.yaml and controller.yaml, the one-job run). Jobs come
# from `powerflex submit` or any participant that speaks the IDL. Checked as deploy/k8s is
# (tests/deploy/k8s_manifests_test.py), not applied to a cluster.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - training-service.yaml
  - online-controller.yaml
