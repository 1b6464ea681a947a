# Nightly scheduled run: submits the pipeline to the long-lived RayCluster (raycluster.yaml).
# A run that finds no new inputs finishes in seconds ("nothing new").
apiVersion: batch/v1
kind: CronJob
metadata:
  name: robosaber-nightly
spec:
  schedule: "15 3 * * *"
  concurrencyPolicy: Forbid
  successfulJobsHistoryLimit: 7
  failedJobsHistoryLimit: 7
  jobTemplate:
    spec:
      backoffLimit: 1
      template:
        spec:
          restartPolicy: Never
          containers:
            - name: submit
              image: ghcr.io/robosaber/robosaber:latest
              command: ["ray", "job", "submit", "--address", "http://robosaber-head-svc:8265", "--",
                        "robosaber", "--lake", "s3://robosaber-lake/prod", "run", "--address", "auto"]
