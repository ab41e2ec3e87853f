# The Fast DDS discovery server: clusters have no multicast, so every participant (servers and robots' clients)
# finds the others through it (configs/qos/fastdds_discovery.xml names it as discovery.lit-serve:11811).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: discovery
  namespace: lit-serve
spec:
  replicas: 1
  selector:
    matchLabels: {app: lit-discovery}
  template:
    metadata:
      labels: {app: lit-discovery}
    spec:
      containers:
        - name: discovery
          image: lit-server
          imagePullPolicy: IfNotPresent
          command: ["fastdds", "discovery", "-i", "0", "-l", "0.0.0.0", "-p", "11811"]
          ports:
            - {name: discovery, containerPort: 11811, protocol: UDP}
---
apiVersion: v1
kind: Service
metadata:
  name: discovery
  namespace: lit-serve
spec:
  selector: {app: lit-discovery}
  ports:
    - {name: discovery, port: 11811, targetPort: 11811, protocol: UDP}
