# Workers: they claim runs from the shared store and write the run files; no HTTP.
#
# GPU workers run SPH, one run at a time, one pod per GPU. They stop with
# `--on-shutdown finish`: a drained or rolled pod lets its run end first, so its grace period
# is the longest run you accept (the API's --max-run-hours, 24 h by default; lower both
# together). A pod killed past it loses its run's lease and the run is requeued elsewhere.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: sphonic-gpu-worker
  labels:
    app.kubernetes.io/name: sphonic
    app.kubernetes.io/component: gpu-worker
spec:
  replicas: 1
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 1
      maxSurge: 0
  selector:
    matchLabels:
      app.kubernetes.io/name: sphonic
      app.kubernetes.io/component: gpu-worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: sphonic
        app.kubernetes.io/component: gpu-worker
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      terminationGracePeriodSeconds: 86400
      containers:
        - name: worker
          image: sphonic:latest
          # Its API on 8081 serves API pods the probe streams of the runs it holds, at the
          # pod's own address.
          args: ["worker", "--data", "/data", "--gpu", "--on-shutdown", "finish",
                 "--bind", "0.0.0.0:8081", "--advertise", "http://$(POD_IP):8081"]
          envFrom:
            - configMapRef:
                name: sphonic
            - secretRef:
                name: sphonic
          env:
            - name: POD_IP
              valueFrom:
                fieldRef:
                  fieldPath: status.podIP
            # The image sets these too; the device plugin picks the GPU.
            - name: NVIDIA_DRIVER_CAPABILITIES
              value: compute,utility,graphics
          ports:
            - name: streams
              containerPort: 8081
          readinessProbe:
            httpGet:
              path: /readyz
              port: streams
            periodSeconds: 10
          livenessProbe:
            httpGet:
              path: /healthz
              port: streams
            periodSeconds: 15
            failureThreshold: 4
          resources:
            requests:
              cpu: "2"
              memory: 4Gi
            limits:
              nvidia.com/gpu: 1
              memory: 32Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        # Scratch: a worker spools the run it records here while it goes up to the bucket
        # (a restarted container repairs and uploads what a crash left in it).
        - name: data
          emptyDir: {}
---
# CPU workers: lumped and FDTD runs. They stop with `--on-shutdown cancel`: a drained pod
# hands its runs back to the queue (interrupted, retried once by another worker) within
# seconds, so the grace period is short.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: sphonic-cpu-worker
  labels:
    app.kubernetes.io/name: sphonic
    app.kubernetes.io/component: cpu-worker
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: sphonic
      app.kubernetes.io/component: cpu-worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: sphonic
        app.kubernetes.io/component: cpu-worker
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      terminationGracePeriodSeconds: 60
      containers:
        - name: worker
          image: sphonic:latest
          args: ["worker", "--data", "/data", "--cpu", "4", "--on-shutdown", "cancel",
                 "--bind", "0.0.0.0:8081", "--advertise", "http://$(POD_IP):8081"]
          envFrom:
            - configMapRef:
                name: sphonic
            - secretRef:
                name: sphonic
          env:
            - name: POD_IP
              valueFrom:
                fieldRef:
                  fieldPath: status.podIP
          ports:
            - name: streams
              containerPort: 8081
          readinessProbe:
            httpGet:
              path: /readyz
              port: streams
            periodSeconds: 10
          livenessProbe:
            httpGet:
              path: /healthz
              port: streams
            periodSeconds: 15
            failureThreshold: 4
          resources:
            requests:
              cpu: "4"
              memory: 4Gi
            limits:
              memory: 16Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        # Scratch: a worker spools the run it records here while it goes up to the bucket
        # (a restarted container repairs and uploads what a crash left in it).
        - name: data
          emptyDir: {}
---
# A voluntary disruption (node drain, cluster upgrade) takes one worker of each kind at a
# time, and each gets its grace period to finish (GPU) or hand back (CPU) its runs.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: sphonic-gpu-worker
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: sphonic
      app.kubernetes.io/component: gpu-worker
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: sphonic-cpu-worker
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: sphonic
      app.kubernetes.io/component: cpu-worker
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: sphonic-api
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: sphonic
      app.kubernetes.io/component: api
