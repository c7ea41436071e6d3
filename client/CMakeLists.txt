# The `transeg` CLI, one target per room (docs/architecture.md):
#   transeg -> commands -> rpc -> io
# io: frame sources, annotation formats, files and ZIPs, the demo report,
# the progress bar (no gRPC); rpc: the stubs' wrapper, the embedded server,
# the resumable uploader, the live window; commands: one file per command,
# the command line, connections, training exports.
add_subdirectory(io)
add_subdirectory(rpc)
add_subdirectory(commands)

transeg_cc_binary(NAME transeg
  SRCS main.cc
  DEPS transeg_client_commands transeg_client_rpc)
