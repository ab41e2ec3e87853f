# lit-server replicas: same config, same model repository; robots' clients spread requests over every live
# replica (docs/serving.md). Liveness and readiness probes on the server's HTTP endpoints (server/http.h);
# SIGTERM drains (answers BUSY, finishes the queue) within the grace period.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: lit-server
  namespace: lit-serve
spec:
  replicas: 2
  selector:
    matchLabels: {app: lit-server}
  template:
    metadata:
      labels: {app: lit-server}
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8090"
        prometheus.io/path: /metrics
    spec:
      terminationGracePeriodSeconds: 30
      containers:
        - name: lit-server
          image: lit-server
          imagePullPolicy: IfNotPresent
          args: ["--config", "/etc/lit/config/server.yaml", "--fastdds-profiles", "/etc/lit/config/fastdds_discovery.xml",
                 "--http-address", "0.0.0.0", "--server-id", "$(POD_NAME)"]
          env:
            # each replica is named after its pod, so replies and logs say which one answered
            - name: POD_NAME
              valueFrom: {fieldRef: {fieldPath: metadata.name}}
          ports:
            - {name: http, containerPort: 8090}
          livenessProbe:
            httpGet: {path: /healthz, port: 8090}
            periodSeconds: 10
          readinessProbe:
            httpGet: {path: /readyz, port: 8090}
            periodSeconds: 5
          resources:
            requests: {cpu: "2", memory: 1Gi}
          volumeMounts:
            - {name: config, mountPath: /etc/lit/config, readOnly: true}
            - {name: models, mountPath: /etc/lit/models/repo, readOnly: true}
      volumes:
        - name: config
          configMap: {name: lit-server-config}
        - name: models
          persistentVolumeClaim: {claimName: lit-models}
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: lit-models
  namespace: lit-serve
spec:
  accessModes: [ReadOnlyMany]
  resources:
    requests: {storage: 1Gi}
