# One replica: the embedded SQLite store has one writer. Recreate, so that the old pod has
# released the volume (and re-queued its running jobs) before the new one starts.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: tubehex
  labels:
    app.kubernetes.io/name: tubehex
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: tubehex
  template:
    metadata:
      labels:
        app.kubernetes.io/name: tubehex
    spec:
      # Longer than TUBEHEX_SHUTDOWN_GRACE plus TUBEHEX_REQUEST_TIMEOUT.
      terminationGracePeriodSeconds: 90
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: tubehex
          image: tubehex:0.1.0
          imagePullPolicy: IfNotPresent
          args: ["serve", "--addr", "0.0.0.0:8080"]
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
          envFrom:
            - configMapRef:
                name: tubehex-config
          env:
            - name: TUBEHEX_CALLBACK_SECRET
              valueFrom:
                secretKeyRef:
                  name: tubehex-secrets
                  key: callback-secret
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            initialDelaySeconds: 5
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              cpu: "2"
              memory: 4Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /data
            - name: secrets
              mountPath: /etc/tubehex
              readOnly: true
            # The root filesystem is read-only; SQLite may need scratch space.
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: tubehex-data
        - name: secrets
          secret:
            secretName: tubehex-secrets
            items:
              - key: api-keys
                path: api-keys
        - name: tmp
          emptyDir: {}
