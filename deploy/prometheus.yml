# Prometheus scraping a fleet of wicket cells: merge into /etc/prometheus/prometheus.yml (docs/daemon.md).
# Each cell's daemon serves /metrics on its `daemon.http` address, loopback by default: set it to the cell
# PC's plant-network address (for example 10.20.1.11:8470) for a Prometheus elsewhere to reach it.
# Every cell gets a `cell` label, the name the line knows it by; deploy/grafana-dashboard.json groups by it.
global:
  scrape_interval: 10s      # the state timeline's resolution; a PackML state shorter than this may not show
  evaluation_interval: 30s

scrape_configs:
  - job_name: wicket-cell
    metrics_path: /metrics
    scrape_timeout: 5s
    static_configs:
      - targets: ["10.20.1.11:8470"]
        labels: {cell: line-1, line: "1"}
      - targets: ["10.20.1.12:8470"]
        labels: {cell: line-2, line: "2"}
      - targets: ["10.20.1.13:8470"]
        labels: {cell: line-3, line: "3"}
