apiVersion: v1
kind: Service
metadata:
  name: tubehex
  labels:
    app.kubernetes.io/name: tubehex
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: tubehex
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
