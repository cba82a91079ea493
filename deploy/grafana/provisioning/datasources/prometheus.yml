# Grafana datasource provisioning: the compose network's Prometheus. The dashboard refers to it
# by this uid.
apiVersion: 1
datasources:
  - name: Prometheus
    uid: socialstar-prometheus
    type: prometheus
    access: proxy
    url: http://prometheus:9090
    isDefault: true
    editable: false
    jsonData:
      timeInterval: 5s
