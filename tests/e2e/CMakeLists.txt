transeg_test_timeout(e2e_timeout 300)
transeg_test_timeout(roles_timeout 600)
add_test(NAME cli_e2e_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_e2e_test.sh $<TARGET_FILE:transeg>
          $<TARGET_FILE:transeg-server>
  WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
set_tests_properties(cli_e2e_test PROPERTIES LABELS e2e TIMEOUT ${e2e_timeout} SKIP_RETURN_CODE 77)
add_test(NAME roles_loop_e2e_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/roles_loop_e2e_test.sh $<TARGET_FILE:transeg>
          $<TARGET_FILE:transeg-server>
  WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
set_tests_properties(roles_loop_e2e_test PROPERTIES LABELS e2e TIMEOUT ${roles_timeout} SKIP_RETURN_CODE 77)
add_test(NAME live_e2e_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/live_e2e_test.sh $<TARGET_FILE:transeg>
          $<TARGET_FILE:transeg-server>
  WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
set_tests_properties(live_e2e_test PROPERTIES LABELS e2e TIMEOUT ${e2e_timeout} SKIP_RETURN_CODE 77)
