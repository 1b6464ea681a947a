# A long-lived KubeRay RayCluster running the robosaber image; jobs are submitted to it with
#   ray job submit --address http://robosaber-head-svc:8265 -- robosaber --lake s3://... run
# Raw inputs are read from the ReadWriteMany claim `robosaber-inbox` at /mnt/inbox (ROBOSABER_INBOX).
apiVersion: ray.io/v1
kind: RayCluster
metadata:
  name: robosaber
spec:
  rayVersion: "2.61.0"
  headGroupSpec:
    rayStartParams:
      dashboard-host: "0.0.0.0"
      num-cpus: "0"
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
            ports:
              - {containerPort: 6379, name: gcs}
              - {containerPort: 8265, name: dashboard}
              - {containerPort: 10001, name: client}
  workerGroupSpecs:
    - groupName: cpu
      replicas: 2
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
    - groupName: gpu
      replicas: 0
      minReplicas: 0
      maxReplicas: 4
      rayStartParams: {}
      template:
        spec:
          volumes:
            - name: inbox
              persistentVolumeClaim: {claimName: robosaber-inbox}
          containers:
            - name: ray-worker
              image: ghcr.io/robosaber/robosaber:latest-gpu
              envFrom:
                - secretRef: {name: robosaber-lake-credentials}
              env:
                - {name: ROBOSABER_INBOX, value: /mnt/inbox}
              volumeMounts:
                - {name: inbox, mountPath: /mnt/inbox}
              resources:
                limits: {cpu: "8", memory: 64Gi, nvidia.com/gpu: 1}
