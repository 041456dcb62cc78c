# A Ray cluster for the full 100-run physics study (`ray up`; see deploy/README.md).
# 8 workers x 32 physical cores = 256 cores; `memetic-mj plan --backend mujoco --runs 100 --cores 256`
# projects the study's wall time on it. Change the instance types, counts and region to yours.
cluster_name: memetic-mj-study
max_workers: 8
upscaling_speed: 1.0
idle_timeout_minutes: 10

provider:
  type: aws
  region: us-west-2
  cache_stopped_nodes: false

auth:
  ssh_user: ubuntu

# Python 3.11 and the Ray version of the project's lock, in one image on every node
docker:
  image: rayproject/ray:2.61.0-py311-cpu
  container_name: memetic_mj
  pull_before_run: true

available_node_types:
  head:
    resources: {"CPU": 4}  # the driver: it merges chunks and writes results, it trains nothing heavy
    node_config:
      InstanceType: m6i.2xlarge
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs: {VolumeSize: 200}
  worker:
    min_workers: 8
    max_workers: 8
    # one chunk (one run) per physical core: MuJoCo runs one thread per chunk (--threads 1)
    resources: {"CPU": 32}
    node_config:
      InstanceType: c6i.16xlarge  # 64 vCPUs = 32 physical cores
      InstanceMarketOptions: {MarketType: spot}  # a lost node's chunks are recomputed

head_node_type: head

# this checkout, on every node (run `ray up` from the repository root)
file_mounts:
  ~/memetic-mj: .
rsync_exclude: [".venv", "**/__pycache__", "runs", ".git"]

setup_commands:
  - pip install --quiet -e "$HOME/memetic-mj[ray]"

head_start_ray_commands:
  - ray stop
  - ulimit -n 65536; ray start --head --port=6379 --num-cpus=4 --autoscaling-config=~/ray_bootstrap_config.yaml

worker_start_ray_commands:
  - ray stop
  - ulimit -n 65536; ray start --address=$RAY_HEAD_IP:6379 --num-cpus=32
