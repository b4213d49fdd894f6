# docker compose -f deploy/docker-compose.yml up --build
services:
  tubehex:
    build:
      context: ..
      dockerfile: Dockerfile
    image: tubehex:0.1.0
    command: ["serve", "--addr", "0.0.0.0:8080"]
    ports:
      - "8080:8080"
    environment:
      TUBEHEX_DATA_DIR: /data
      TUBEHEX_LOG_FORMAT: json
      TUBEHEX_WORKERS: "2"
      TUBEHEX_QUEUE_CAPACITY: "1024"
      # Uncomment to require API keys and sign callbacks:
      # TUBEHEX_API_KEYS: "replace-me"
      # TUBEHEX_CALLBACK_SECRET: "replace-me"
    volumes:
      - tubehex-data:/data
    healthcheck:
      test: ["CMD", "bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/8080 && printf 'GET /healthz HTTP/1.0\\r\\n\\r\\n' >&3 && head -n 1 <&3 | grep -q ' 200 '"]
      interval: 10s
      timeout: 3s
      retries: 3
    stop_grace_period: 60s
    restart: unless-stopped
volumes:
  tubehex-data:
