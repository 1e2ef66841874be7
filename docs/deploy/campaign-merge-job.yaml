# The merge of the Indexed Job's shards (after it completed): writes
# /data/run1/campaign/campaign.csv and campaign.md, or fails naming the missing shards.
apiVersion: batch/v1
kind: Job
metadata:
  name: rov-campaign-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.org/rov-control/campaign:0.1.0
          command: ["/usr/local/bin/campaign"]
          args: ["merge", "/data/run1"]
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: rov-campaign-data
