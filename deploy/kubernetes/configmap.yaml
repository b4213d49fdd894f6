# Service options, as the environment variables of `tubehex serve` (see `tubehex serve --help`).
apiVersion: v1
kind: ConfigMap
metadata:
  name: tubehex-config
  labels:
    app.kubernetes.io/name: tubehex
data:
  TUBEHEX_DATA_DIR: /data
  TUBEHEX_LOG_FORMAT: json
  # Two meshing threads and two concurrent jobs: the container's CPU limit.
  TUBEHEX_WORKERS: "2"
  TUBEHEX_THREADS: "2"
  TUBEHEX_QUEUE_CAPACITY: "1024"
  TUBEHEX_JOB_TIMEOUT: "600"
  TUBEHEX_REQUEST_TIMEOUT: "60"
  TUBEHEX_MAX_BODY_BYTES: "33554432"
  TUBEHEX_MAX_VERTICES: "100000"
  TUBEHEX_MAX_HEXES: "2000000"
  TUBEHEX_MAX_ATTEMPTS: "3"
  TUBEHEX_SHUTDOWN_GRACE: "20"
  TUBEHEX_API_KEYS_FILE: /etc/tubehex/api-keys
