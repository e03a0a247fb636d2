# hadolint configuration. No rule is ignored: `hadolint Dockerfile` reports nothing.
failure-threshold: info
ignored: []
