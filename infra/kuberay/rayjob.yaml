# One batch run of the whole pipeline against the shared lake, on a cluster KubeRay creates for it
# and tears down afterwards. `kubectl apply -f infra/kuberay/rayjob.yaml`
# Tables live in the bucket; raw inputs (maps, recordings) are read from the ReadWriteMany volume
# claim `robosaber-inbox`, mounted at /mnt/inbox on every pod (ROBOSABER_INBOX).
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: robosaber-run
spec:
  entrypoint: robosaber --lake s3://robosaber-lake/prod run --address auto
  shutdownAfterJobFinishes: true
  ttlSecondsAfterFinished: 3600
  runtimeEnvYAML: |
    env_vars:
      ROBOSABER_LAKE: s3://robosaber-lake/prod
  rayClusterSpec:
    rayVersion: "2.61.0"
    headGroupSpec:
      rayStartParams: {dashboard-host: "0.0.0.0", num-cpus: "0"}
      template:
        spec:
          volumes:
            - name: inbox
              persistentVolumeClaim: {claimName: robosaber-inbox}
          containers:
            - name: ray-head
              image: ghcr.io/robosaber/robosaber:latest
              envFrom:
                - secretRef: {name: robosaber-lake-credentials}
              env:
                - {name: ROBOSABER_INBOX, value: /mnt/inbox}
              volumeMounts:
                - {name: inbox, mountPath: /mnt/inbox}
              resources:
                limits: {cpu: "4", memory: 16Gi}
    workerGroupSpecs:
      - groupName: cpu
        replicas: 4
        minReplicas: 1
        maxReplicas: 16
        rayStartParams: {}
        template:
          spec:
            volumes:
              - name: inbox
                persistentVolumeClaim: {claimName: robosaber-inbox}
            containers:
              - name: ray-worker
                image: ghcr.io/robosaber/robosaber:latest
                envFrom:
                  - secretRef: {name: robosaber-lake-credentials}
                env:
                  - {name: ROBOSABER_INBOX, value: /mnt/inbox}
                volumeMounts:
                  - {name: inbox, mountPath: /mnt/inbox}
                resources:
                  limits: {cpu: "16", memory: 64Gi}
