# The data folder: the SQLite job database and the job files.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: tubehex-data
  labels:
    app.kubernetes.io/name: tubehex
spec:
  accessModes:
    - ReadWriteOnce
  resources:
    requests:
      storage: 20Gi
