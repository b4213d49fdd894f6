# API keys (one per line) and the callback signing secret. Replace the placeholders, or
# create the secret out of band:
#   kubectl create secret generic tubehex-secrets --from-file=api-keys=keys.txt \
#     --from-literal=callback-secret="$(openssl rand -hex 32)"
apiVersion: v1
kind: Secret
metadata:
  name: tubehex-secrets
  labels:
    app.kubernetes.io/name: tubehex
type: Opaque
stringData:
  api-keys: |
    # one key per line
    replace-me-with-a-long-random-key
  callback-secret: replace-me-with-a-random-secret
