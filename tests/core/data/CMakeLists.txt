transeg_cc_test(NAME label_png_test SRCS label_png_test.cc DEPS transeg_core_data)
transeg_cc_test(NAME ontology_test SRCS ontology_test.cc DEPS transeg_core_data)
transeg_cc_test(NAME datasets_test SRCS datasets_test.cc DEPS transeg_core_data)
transeg_cc_test(NAME synthetic_test SRCS synthetic_test.cc DEPS transeg_core_data)
