# Nightly scheduled run: submits a job to the long-lived RayCluster (raycluster.yaml) that first
# fetches the newest BeatSaver maps into the inbox (the head mounts the `robosaber-inbox` claim at
# /mnt/inbox; the download cache lives on it too, so cached files are hard-linked, not copied) and
# then runs the stage graph. `;`, not `&&`: a failed fetch is in the job's logs and the run still
# ingests what did arrive. A run that finds no new inputs finishes in seconds ("nothing new").
# More sources: add e.g. `robosaber ... fetch beatleader --player <id> --limit 50 ...;` before the run.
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
              command: ["ray", "job", "submit", "--address", "http://robosaber-head-svc:8265", "--", "sh", "-c",
                        "robosaber --lake s3://robosaber-lake/prod fetch beatsaver --latest 50 --cache-dir /mnt/inbox/.fetch-cache --no-progress; robosaber --lake s3://robosaber-lake/prod run --address auto"]
