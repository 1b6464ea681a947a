# Ray cluster launcher config: `ray up infra/ray/cluster.yaml`, then
#   ray job submit --address http://<head>:8265 -- robosaber --lake s3://robosaber-lake/prod --set inbox=/mnt/inbox run
# (raw inputs come from a folder every node mounts, e.g. an EFS/NFS share at /mnt/inbox)
# Every node runs the robosaber image (infra/docker/Dockerfile) pushed to your registry.
cluster_name: robosaber
max_workers: 16
upscaling_speed: 1.0
idle_timeout_minutes: 10
docker:
  image: ghcr.io/robosaber/robosaber:latest
  container_name: robosaber
  pull_before_run: true
  run_options: ["--ulimit nofile=65536:65536"]
provider:
  type: aws
  region: us-west-2
  cache_stopped_nodes: false
auth:
  ssh_user: ubuntu
available_node_types:
  head:
    node_config:
      InstanceType: m6i.2xlarge
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs: {VolumeSize: 200}
    resources: {}
    min_workers: 0
    max_workers: 0
  cpu_worker:
    node_config:
      InstanceType: c6i.8xlarge
    resources: {}
    min_workers: 1
    max_workers: 12
  gpu_worker:
    node_config:
      InstanceType: g5.2xlarge
    resources: {}
    min_workers: 0
    max_workers: 4
head_node_type: head
setup_commands:
  - robosaber --help > /dev/null
head_start_ray_commands:
  - ray stop
  - ray start --head --port=6379 --dashboard-host=0.0.0.0 --autoscaling-config=~/ray_bootstrap_config.yaml
worker_start_ray_commands:
  - ray stop
  - ray start --address=$RAY_HEAD_IP:6379
