transeg_cc_test(NAME labelling_service_test SRCS labelling_service_test.cc
  DEPS transeg_server_lib transeg_client_lib transeg_core_io opencv_core opencv_imgcodecs
  LABELS integration)
