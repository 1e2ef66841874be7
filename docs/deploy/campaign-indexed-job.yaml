# The robustness campaign as a Kubernetes Indexed Job: one pod per shard, each finding its
# shard in JOB_COMPLETION_INDEX (set by Kubernetes, 0-based) and JOB_COMPLETIONS (set
# below: keep it equal to spec.completions), writing to a shared volume; then a merge Job.
# The image is yours: any image with the release binary of examples/campaign at
# /usr/local/bin/campaign (e.g. built FROM rust, `cargo build --release --example
# campaign`, copied into a slim image).
#
#   kubectl apply -f docs/deploy/campaign-indexed-job.yaml
#   kubectl wait --for=condition=complete job/rov-campaign --timeout=24h
#   kubectl apply -f docs/deploy/campaign-merge-job.yaml
apiVersion: batch/v1
kind: Job
metadata:
  name: rov-campaign
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2      # a failed shard is retried alone (Kubernetes 1.29+)
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example.org/rov-control/campaign:0.1.0
          command: ["/usr/local/bin/campaign"]
          args: ["--missions", "100000", "--threads", "2", "--out", "/data/run1"]
          env:
            - name: JOB_COMPLETIONS
              value: "8"       # = spec.completions
          resources:
            requests: { cpu: "2", memory: 256Mi }
            limits: { cpu: "2", memory: 512Mi }
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: rov-campaign-data   # ReadWriteMany: every pod writes its shard
