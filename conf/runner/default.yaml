model_uri: models:/contactguard-collision@champion
sensor_timeout_s: 0.05
osc:
  host: 127.0.0.1
  port: 9001
  prefix: /contactguard
