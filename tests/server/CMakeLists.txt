# The fixture the service tests share: a real server and blackswan uploads.
transeg_cc_library(NAME transeg_server_test_fixture
  SRCS server_fixture.cc
  DEPS transeg_server transeg_testing transeg_core_io GTest::gtest absl::strings gRPC::grpc++)
transeg_cc_test(NAME labelling_service_test SRCS labelling_service_test.cc
  DEPS transeg_server_test_fixture transeg_server transeg_client_commands transeg_core_io opencv_core opencv_imgcodecs
  LABELS integration)
transeg_cc_test(NAME segmentation_service_test SRCS segmentation_service_test.cc DEPS transeg_server_test_fixture transeg_server transeg_core_eval transeg_core_vit opencv_imgcodecs LABELS integration)
transeg_cc_test(NAME auth_test SRCS auth_test.cc DEPS transeg_server transeg_core_io LABELS integration)
transeg_cc_test(NAME live_service_test SRCS live_service_test.cc
  DEPS transeg_server_test_fixture transeg_server transeg_core_propagation transeg_core_features transeg_core_data transeg_core_io
       transeg_core_vit opencv_imgcodecs opencv_imgproc
  LABELS integration)
transeg_cc_test(NAME selection_service_test SRCS selection_service_test.cc
  DEPS transeg_server_test_fixture transeg_server transeg_client_commands transeg_core_selection transeg_core_features transeg_core_sde transeg_core_store transeg_core_io
  LABELS integration TIMEOUT 300)
transeg_cc_test(NAME propagation_service_test SRCS propagation_service_test.cc DEPS transeg_server_test_fixture transeg_server transeg_client_commands transeg_core_propagation transeg_core_io LABELS integration TIMEOUT 600)
transeg_cc_test(NAME model_catalog_test SRCS model_catalog_test.cc
  DEPS transeg_server opencv_core nlohmann_json::nlohmann_json)
transeg_cc_test(NAME model_reload_test SRCS model_reload_test.cc
  DEPS transeg_server transeg_client_commands transeg_core_io transeg_core_store
  LABELS integration)
transeg_cc_test(NAME call_limit_test SRCS call_limit_test.cc
  DEPS transeg_server_test_fixture transeg_server transeg_core_io LABELS integration)
transeg_cc_test(NAME rpc_metrics_test SRCS rpc_metrics_test.cc
  DEPS transeg_server_test_fixture transeg_server transeg_proto LABELS integration)
transeg_cc_test(NAME metrics_http_server_test SRCS metrics_http_server_test.cc
  DEPS transeg_server_test_fixture transeg_server prometheus-cpp::core)
transeg_cc_test(NAME stored_propagation_test SRCS stored_propagation_test.cc
  DEPS transeg_server_jobs transeg_core_store)
transeg_cc_test(NAME job_runner_test SRCS job_runner_test.cc DEPS transeg_server_job_runner absl::time)
transeg_cc_test(NAME worker_stream_test SRCS worker_stream_test.cc
  DEPS transeg_server_worker_stream transeg_server_test_fixture transeg_proto absl::time)
transeg_cc_test(NAME stored_scoring_test SRCS stored_scoring_test.cc
  DEPS transeg_server_jobs transeg_core_store opencv_imgcodecs)
