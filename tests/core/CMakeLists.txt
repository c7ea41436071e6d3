add_subdirectory(util)
add_subdirectory(io)
add_subdirectory(store)
add_subdirectory(data)
