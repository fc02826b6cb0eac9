# TypeScript message and service descriptors from ../proto with protoc-gen-es (protobuf-es v2),
# the single source the page's gRPC-Web client is generated from.
version: v2
inputs:
  - directory: ../proto
plugins:
  - local: protoc-gen-es
    out: src/gen
    opt: target=ts
clean: true
