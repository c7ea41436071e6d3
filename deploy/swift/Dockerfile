# OpenStack Swift all-in-one with the S3 API (s3api + tempauth), from Debian
# 12's packages: the S3-compatible bucket of deploy/k8s/try-in-cluster, for
# trying transeg's replicas in a cluster. One copy of every object on one
# volume, so it is not a production store: use a real bucket there
# (docs/deploy.md, "Beyond one replica"). The build context is this
# directory:
#   docker build -f deploy/swift/Dockerfile -t transeg-swift:0.1.0 deploy/swift
# The same image runs make-bucket, the Job that creates transeg's bucket.
# tests/deploy/validate_manifests.py checks this file against the manifests.
FROM debian:12-slim
# policy-rc.d keeps the packages' maintainer scripts from starting services
# during the build; memcached because tempauth needs a cache; curl signs
# make-bucket's request (--aws-sigv4).
RUN printf '#!/bin/sh\nexit 101\n' >/usr/sbin/policy-rc.d \
 && chmod 0755 /usr/sbin/policy-rc.d \
 && apt-get update \
 && apt-get install -y --no-install-recommends \
      ca-certificates \
      curl \
      memcached \
      python3-swift \
      swift \
      swift-account \
      swift-container \
      swift-object \
      swift-proxy \
 && rm -f /usr/sbin/policy-rc.d \
 && rm -rf /var/lib/apt/lists/*
RUN groupadd --system --gid 10002 swift-aio \
 && useradd --system --uid 10002 --gid 10002 --no-create-home \
      --home-dir /srv/swift --shell /usr/sbin/nologin swift-aio \
 && install -d -o 10002 -g 10002 -m 0750 /srv/swift
COPY swift.conf /etc/swift/swift.conf
COPY proxy-server.conf account-server.conf container-server.conf object-server.conf /etc/swift-aio/
COPY swift-aio.sh /usr/local/bin/swift-aio
COPY make-bucket.sh /usr/local/bin/make-bucket
USER 10002:10002
VOLUME /srv/swift
EXPOSE 8080
HEALTHCHECK --interval=15s --timeout=5s --start-period=120s --retries=3 \
  CMD ["curl", "-fsS", "-o", "/dev/null", "http://127.0.0.1:8080/healthcheck"]
ENTRYPOINT ["swift-aio"]
