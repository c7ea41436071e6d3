transeg_cc_test(NAME labelling_service_test SRCS labelling_service_test.cc
  DEPS transeg_server_lib transeg_client_lib transeg_core_io opencv_core opencv_imgcodecs
  LABELS integration)
transeg_cc_test(NAME segmentation_service_test SRCS segmentation_service_test.cc DEPS transeg_server_lib transeg_core_eval transeg_core_vit opencv_imgcodecs LABELS integration)
transeg_cc_test(NAME auth_test SRCS auth_test.cc DEPS transeg_server_lib transeg_core_io LABELS integration)
transeg_cc_test(NAME live_service_test SRCS live_service_test.cc
  DEPS transeg_server_lib transeg_core_propagation transeg_core_features transeg_core_data transeg_core_io
       transeg_core_vit opencv_imgcodecs opencv_imgproc
  LABELS integration)
