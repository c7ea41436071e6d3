#!/bin/bash
# make-bucket ENDPOINT BUCKET [REGION]: creates BUCKET (a name, or
# s3://BUCKET[/PREFIX] as transeg-server's --blobs takes it) on the
# S3-compatible service at ENDPOINT (scheme://host[:port]) with the
# credentials in AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY, signed with
# AWS Signature V4 by curl itself (--aws-sigv4). REGION (default AWS_REGION, else us-east-1)
# is the region the signature names. Waits up to MAKE_BUCKET_WAIT_SECONDS
# (default 300) for the service to answer. Exit 0 when the bucket was made
# or is ours already, so the Job of deploy/k8s/try-in-cluster can run again.
set -euo pipefail

endpoint=${1:?usage: make-bucket ENDPOINT BUCKET [REGION]}
bucket=${2:?usage: make-bucket ENDPOINT BUCKET [REGION]}
region=${3:-${AWS_REGION:-us-east-1}}
: "${AWS_ACCESS_KEY_ID:?AWS_ACCESS_KEY_ID is not set}"
: "${AWS_SECRET_ACCESS_KEY:?AWS_SECRET_ACCESS_KEY is not set}"
endpoint=${endpoint%/}
bucket=${bucket#s3://}
bucket=${bucket%%/*}
host=${endpoint#*://}
host=${host%%/*}
host=${host%:*}

# The credentials go through a netrc file, not --user: curl splits --user
# at the first ':', and tempauth's access keys are ACCOUNT:USER.
umask 077
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf 'machine %s login %s password %s\n' "$host" "$AWS_ACCESS_KEY_ID" \
  "$AWS_SECRET_ACCESS_KEY" >"$tmp/netrc"
# us-east-1 is S3's default location and takes no body; other regions name
# themselves (Swift's s3api refuses a location other than its own).
body=""
if [[ $region != us-east-1 ]]; then
  body="<CreateBucketConfiguration><LocationConstraint>$region</LocationConstraint></CreateBucketConfiguration>"
fi
# S3 wants the payload's SHA-256 in a header (curl 7.88 does not add it).
body_sha256=$(printf %s "$body" | sha256sum | cut -d' ' -f1)

deadline=$((SECONDS + ${MAKE_BUCKET_WAIT_SECONDS:-300}))
while :; do
  code=$(curl -sS -o "$tmp/body" -w '%{http_code}' --max-time 30 \
    --netrc-file "$tmp/netrc" --aws-sigv4 "aws:amz:$region:s3" \
    -H "x-amz-content-sha256: $body_sha256" -X PUT --data-binary "$body" \
    "$endpoint/$bucket") || code=000
  case $code in
    200) echo "make-bucket: created $bucket at $endpoint"; exit 0 ;;
    409)
      if grep -q BucketAlreadyOwnedByYou "$tmp/body"; then
        echo "make-bucket: $bucket exists at $endpoint and is ours"; exit 0
      fi
      echo "make-bucket: $bucket exists and belongs to someone else:" >&2
      cat "$tmp/body" >&2; exit 1 ;;
    000 | 502 | 503 | 504)
      if ((SECONDS >= deadline)); then
        echo "make-bucket: $endpoint did not answer in time" >&2; exit 1
      fi
      echo "make-bucket: $endpoint not ready ($code), retrying"
      sleep 5 ;;
    *) echo "make-bucket: PUT $endpoint/$bucket answered $code:" >&2
       cat "$tmp/body" >&2; echo >&2; exit 1 ;;
  esac
done
