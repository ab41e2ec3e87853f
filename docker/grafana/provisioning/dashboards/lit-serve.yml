apiVersion: 1
providers:
  - name: lit-serve
    type: file
    options:
      path: /var/lib/grafana/dashboards
