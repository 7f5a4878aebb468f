# API nodes: HTTP, WebSockets and downloads; no worker of their own (--workers none).
# Any number of replicas: they share the store, so any of them answers for any run.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: sphonic-api
  labels:
    app.kubernetes.io/name: sphonic
    app.kubernetes.io/component: api
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: sphonic
      app.kubernetes.io/component: api
  template:
    metadata:
      labels:
        app.kubernetes.io/name: sphonic
        app.kubernetes.io/component: api
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      # An API pod runs no solver: SIGTERM closes its WebSockets with 1001 and it exits.
      terminationGracePeriodSeconds: 30
      containers:
        - name: api
          image: sphonic:latest
          args: ["serve", "--bind", "0.0.0.0:8080", "--data", "/data", "--workers", "none"]
          envFrom:
            - configMapRef:
                name: sphonic
            - secretRef:
                name: sphonic
          ports:
            - name: http
              containerPort: 8080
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
            periodSeconds: 15
            failureThreshold: 4
          resources:
            requests:
              cpu: 500m
              memory: 512Mi
            limits:
              memory: 2Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        # Scratch: the run files are in the bucket (SPHONIC_STORE); an API pod only checks
        # that it can write here (/readyz).
        - name: data
          emptyDir: {}
---
apiVersion: v1
kind: Service
metadata:
  name: sphonic
  labels:
    app.kubernetes.io/name: sphonic
spec:
  selector:
    app.kubernetes.io/name: sphonic
    app.kubernetes.io/component: api
  ports:
    - name: http
      port: 80
      targetPort: http
