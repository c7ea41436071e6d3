# The core library, one target per concern, added in layer order: a module may
# only link the ones above it. None of them links gRPC or protobuf.
add_subdirectory(util)
add_subdirectory(io)
add_subdirectory(nn)
add_subdirectory(vit)
add_subdirectory(data)
add_subdirectory(store)
add_subdirectory(eval)
add_subdirectory(features)
add_subdirectory(propagation)
add_subdirectory(sde)
add_subdirectory(selection)
