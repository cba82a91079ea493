# Grafana dashboard provisioning: every JSON file under /etc/grafana/dashboards (mounted from
# deploy/grafana/dashboards) appears in the `socialstar` folder.
apiVersion: 1
providers:
  - name: socialstar
    folder: socialstar
    type: file
    disableDeletion: true
    allowUiUpdates: false
    options:
      path: /etc/grafana/dashboards
      foldersFromFilesStructure: false
