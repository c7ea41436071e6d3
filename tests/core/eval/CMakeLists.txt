transeg_cc_test(NAME confusion_matrix_test SRCS confusion_matrix_test.cc DEPS transeg_core_eval)
transeg_cc_test(NAME davis_test SRCS davis_test.cc DEPS transeg_core_eval)
transeg_cc_test(NAME score_test SRCS score_test.cc DEPS transeg_core_eval)
transeg_cc_test(NAME pictures_test SRCS pictures_test.cc DEPS transeg_core_eval)
